"""fmu_src/plant"""
