"""build_tools/sweep"""
