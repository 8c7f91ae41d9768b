"""Build ``planner._aot_kernels``: the kernels of `planner._aot_spec`, compiled ahead of time.

Run by ``setup.py`` at install (``pip install .`` and ``pip install -e .``) through
`extension`; by hand: ``python -m planner._aot_build [OUTPUT_DIR]``. Uses numba's ``pycc``
(deprecated by numba, still shipped in 0.68); the machine code is for the CPU it is built on
(the install's), which `planner._aot` checks before using it.

Each kernel is compiled from the same Python source as its JIT dispatcher, with the same
callees; nothing here changes what a kernel computes.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import sys
import warnings
from typing import ClassVar

EXTENSION = "_aot_kernels"


def make_cc():
    """A ``numba.pycc.CC`` with every kernel of `planner._aot_spec.KERNELS` exported, for the
    host CPU, into the package ``planner``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's own deprecation notice
        from numba.pycc import CC

    from planner import _aot_spec
    from planner._aot import build_stamp

    cc = CC(EXTENSION, source_module=sys.modules[__name__])
    stamp = build_stamp()
    cc.target_cpu = stamp["name"]
    for module_name, kernels in _aot_spec.KERNELS.items():
        module = importlib.import_module(module_name)
        for name, signatures in kernels.items():
            py_func = getattr(module, name).py_func
            for n, args in enumerate(signatures):
                cc.export(_aot_spec.symbol(module_name, name, n), args)(py_func)
    # The CPU and the sources the module is built for; `planner._aot` compares them with the
    # running host's and the installed files'.
    cc.export("build_stamp", "unicode_type()")(_constant(json.dumps(stamp, sort_keys=True)))
    return cc


def _constant(text: str):
    def build_stamp():
        return text

    return build_stamp


@contextlib.contextmanager
def aot_codegen():
    """Two corrections to pycc's code generation, for the duration of a build (numba's classes
    are patched and restored; the JIT is not touched):

    - compile for the host's exact feature set, as the JIT does. pycc passes only the CPU's
      name to LLVM, which then assumes every feature of that model; a virtual machine may hide
      some (AVX-512 on a server model) and the code would stop on an illegal instruction;
    - unpickle each constant the wrapper needs once per process. Returning an array needs
      the ``ndarray`` class, which numba stores pickled; its JIT memoises the unpickling, but
      the pycc build of ``numba_unpickle`` calls ``pickle.loads`` every time, ~0.8 µs for
      each array a kernel returns (a plan's kernels return dozens). Here the generated code
      keeps the object in a global after the first call.
    """
    from llvmlite import ir
    from numba.core import cgutils, codegen, pythonapi

    features_cls, api_cls = codegen.AOTCPUCodegen, pythonapi.PythonAPI
    saved_features, saved_unserialize = features_cls._customize_tm_features, api_cls.unserialize

    def unserialize_once(self, structptr):
        if not isinstance(structptr, ir.GlobalVariable):
            return saved_unserialize(self, structptr)
        name = f"{structptr.name}.unpickled"
        try:
            slot = self.module.get_global(name)
        except KeyError:
            slot = ir.GlobalVariable(self.module, self.pyobj, name=name)
            slot.linkage = "internal"
            slot.initializer = ir.Constant(self.pyobj, None)
        with self.builder.if_then(cgutils.is_null(self.builder, self.builder.load(slot)),
                                  likely=False):
            # The slot keeps the new reference for the rest of the process.
            self.builder.store(saved_unserialize(self, structptr), slot)
        obj = self.builder.load(slot)
        self.incref(obj)  # the caller's reference, as unserialize returns a new one
        return obj

    features_cls._customize_tm_features = lambda self: self._get_host_cpu_features()
    api_cls.unserialize = unserialize_once
    try:
        yield
    finally:
        features_cls._customize_tm_features = saved_features
        api_cls.unserialize = saved_unserialize


def setup_kwargs() -> dict:
    """``ext_modules`` and ``cmdclass`` for setuptools' ``setup()`` (``setup.py``).

    Never fails the install: without pycc, a C compiler or Python's headers the package is
    installed without the extension and the kernels compile on first use, as before.
    """
    from setuptools.command.build_ext import build_ext

    def skip(why: object) -> None:
        print(f"planner: kernels not compiled ahead of time ({why}); the first plan will "
              "compile them (numba JIT)", file=sys.stderr)

    class BuildKernels(build_ext):
        """setuptools' build_ext, which also LLVM-compiles the kernels (pycc)."""

        failed: ClassVar[set[str]] = set()
        extensions: list

        def build_extension(self, ext) -> None:
            # Always: the extension's inputs are the kernel sources, which build_ext's
            # timestamp check does not know about.
            self.force = True
            try:
                with aot_codegen():
                    ext._prepare_object_files(self)  # the kernels' object file
                super().build_extension(ext)
            except Exception as exc:  # any failure: install without it
                skip(exc)
                self.failed.add(ext.name)

        def _built(self) -> list:
            return [e for e in self.extensions if e.name not in self.failed]

        def copy_extensions_to_source(self) -> None:
            saved, self.extensions = self.extensions, self._built()
            try:
                super().copy_extensions_to_source()
            finally:
                self.extensions = saved

        def get_outputs(self) -> list[str]:
            saved, self.extensions = self.extensions, self._built()
            try:
                return super().get_outputs()
            finally:
                self.extensions = saved

    try:
        ext = make_cc().distutils_extension()
    except Exception as exc:
        skip(exc)
        return {}
    return {"ext_modules": [ext], "cmdclass": {"build_ext": BuildKernels}}


def main(argv: list[str]) -> int:
    cc = make_cc()
    if argv:
        cc.output_dir = argv[0]
    cc.verbose = True
    with aot_codegen():
        cc.compile()
    print(f"wrote {cc.output_file} in {cc.output_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
