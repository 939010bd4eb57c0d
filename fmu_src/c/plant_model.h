/* plant_model.h: the state of the PneumaticPlant C twin (fmu_src/plant.py, PneumaticPlantModel). */
#ifndef PLANT_MODEL_H
#define PLANT_MODEL_H

typedef struct {
    double p, dp, pc, x, v, z;      /* valve pressure and rate, chamber pressure, position, velocity, bristles */
    double time;                    /* model time [s] */
    double surface, surface_rate;   /* surface offset held over the step, and its rate over the last step */
} ModelData;

#endif
