"""build_tools/cosim"""
