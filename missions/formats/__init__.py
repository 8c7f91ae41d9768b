"""Mission file formats: QGC .plan, QGC WPL 110 .waypoints, GeoJSON."""
