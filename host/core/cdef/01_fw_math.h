/* cdef of firmware/core/include/fw_math.h: portable float32 elementary functions. */
static const float FW_PI_F;
static const float FW_HALF_PI_F;
static const float FW_TWO_PI_F;
static const float FW_TRIG_MAX_ARG_RAD;

float fw_sinf(float x_rad);
float fw_cosf(float x_rad);
void fw_sincosf(float x_rad, float *s, float *c);
float fw_atan2f(float y, float x);
float fw_atanf(float x);
float fw_sqrtf(float x);
float fw_wrap_pi(float x_rad);
int fw_isfinite(float x);
float fw_fabsf(float x);
float fw_clampf(float x, float lo, float hi);
