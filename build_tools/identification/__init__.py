"""build_tools/identification"""
