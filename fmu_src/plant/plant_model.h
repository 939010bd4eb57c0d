/* plant_model.h: the state of the PneumaticPlant C twin (fmu_src/plant/model.py, PneumaticPlantModel). */
#ifndef PLANT_MODEL_H
#define PLANT_MODEL_H

#include <stdint.h>

typedef struct {
    double p, dp, pc, x, v, z;      /* valve pressure and rate, chamber pressure, position, velocity, bristles */
    double time;                    /* model time [s] */
    double surface, surface_rate;   /* surface offset held over the step, and its rate over the last step */
    uint64_t noise_state;           /* SensorNoise: the splitmix64 state */
    double pressure_error, force_error;  /* the sensor errors of the current outputs [bar], [N] */
} ModelData;

#endif
