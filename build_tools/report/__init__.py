"""build_tools/report"""
