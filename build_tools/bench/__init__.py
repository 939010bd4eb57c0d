"""build_tools/bench"""
