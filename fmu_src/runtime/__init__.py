"""fmu_src/runtime"""
