"""Compile step: SymPy -> NumPy callables."""

from idapbc.numeric._compile import CompiledDesign, CompiledModel, compile_design, compile_model
from idapbc.numeric._ph import CompiledPHDesign, compile_ph_design

__all__ = ["CompiledPHDesign", "compile_ph_design", "CompiledDesign", "CompiledModel", "compile_design", "compile_model"]
