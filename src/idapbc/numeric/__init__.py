"""Compile step: SymPy -> NumPy callables."""

from idapbc.numeric._compile import CompiledDesign, CompiledModel, compile_design, compile_model

__all__ = ["CompiledDesign", "CompiledModel", "compile_design", "compile_model"]
