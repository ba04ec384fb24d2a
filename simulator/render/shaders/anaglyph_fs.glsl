// Red-cyan anaglyph from the two eye images (Dubois least-squares matrices, applied to
// linear colour).
#include "common.glsl"

uniform sampler2D left_eye;
uniform sampler2D right_eye;

in vec2 v_uv;
out vec4 out_colour;

void main() {
    vec3 l = srgb_to_linear(texture(left_eye, v_uv).rgb);
    vec3 r = srgb_to_linear(texture(right_eye, v_uv).rgb);
    mat3 ml = mat3(0.437, -0.062, -0.048, 0.449, -0.062, -0.050, 0.164, -0.024, -0.017);
    mat3 mr = mat3(-0.011, 0.377, -0.026, -0.032, 0.761, -0.093, -0.007, 0.009, 1.234);
    out_colour = vec4(linear_to_srgb(ml * l + mr * r), 1.0);
}
