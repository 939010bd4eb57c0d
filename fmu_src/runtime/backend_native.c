/* backend_native.c: the native back end of the framework, for the C twins.
 *
 * The model (controller_model.c or plant_model.c) implements model_start,
 * model_apply_params, model_do_step and model_safe_outputs. Its whole state is
 * ModelData inside the framework's Snapshot, so the instance and FMU-state hooks
 * have nothing to add: no resource is read (a planner model is baked in), no
 * memory is allocated, and an FMU state is the Snapshot alone.
 */
#include "framework.h"

FW_INTERNAL int model_instantiate(ModelInstance *comp, const char *resource_location) {
    (void)comp;
    (void)resource_location;
    return 0;
}

FW_INTERNAL int model_free(ModelInstance *comp) {
    (void)comp;
    return 0;
}

FW_INTERNAL const char *model_unavailable(ModelInstance *comp) {
    (void)comp;
    return NULL;
}

FW_INTERNAL FwStatus model_reset(ModelInstance *comp) {
    (void)comp;
    return FW_OK;
}

FW_INTERNAL int model_state_save(ModelInstance *comp, int slot) {
    (void)comp;
    (void)slot;
    return 0;
}

FW_INTERNAL int model_state_restore(ModelInstance *comp, int slot) {
    (void)comp;
    (void)slot;
    return 0;
}

FW_INTERNAL void model_state_free(ModelInstance *comp, int slot) {
    (void)comp;
    (void)slot;
}

FW_INTERNAL void model_state_bytes(ModelInstance *comp, int slot, const unsigned char **data, size_t *size) {
    (void)comp;
    (void)slot;
    *data = NULL;
    *size = 0;
}

FW_INTERNAL int model_state_load(ModelInstance *comp, int slot, const unsigned char *data, size_t size) {
    (void)slot;
    (void)data;
    if (size != 0) {
        fw_log(comp, FW_ERROR, "a native FMU state carries no back-end bytes, this one has %lu",
               (unsigned long)size);
        return 1;
    }
    return 0;
}
