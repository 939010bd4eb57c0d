"""build_tools/export"""
