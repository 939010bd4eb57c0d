"""fmu_src/controller"""
