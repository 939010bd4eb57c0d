"""build_tools/experiments"""
