// Screen-space ambient occlusion (hemisphere samples around the normal), at reduced size.
#include "common.glsl"

#ifndef SSAO_SAMPLES
#define SSAO_SAMPLES 12
#endif

uniform sampler2D normal_depth;
uniform vec4 proj_info;
uniform mat4 proj;
uniform mat3 view_rotation;          // world -> view, for normals
uniform vec3 kernel[SSAO_SAMPLES];   // hemisphere offsets (z up), length <= 1
uniform float radius;                // metres
uniform float max_depth;             // beyond this the occlusion fades out (m)

in vec2 v_uv;
out float out_ao;

void main() {
    vec4 nd = texture(normal_depth, v_uv);
    if (nd.w <= 0.0 || nd.w > max_depth) {
        out_ao = 1.0;
        return;
    }
    vec3 p = view_position(v_uv, nd.w, proj_info);
    vec3 n = normalize(view_rotation * nd.xyz);
    // interleaved gradient noise rotates the kernel per pixel; the blur pass evens it out
    float angle = 6.2831853 * fract(52.9829189 * fract(dot(gl_FragCoord.xy, vec2(0.06711056, 0.00583715))));
    vec3 random = vec3(cos(angle), sin(angle), 0.0);
    vec3 t = normalize(random - n * dot(random, n) + vec3(1e-4, 0.0, 0.0));
    vec3 b = cross(n, t);
    mat3 tbn = mat3(t, b, n);
    float occlusion = 0.0;
    for (int i = 0; i < SSAO_SAMPLES; ++i) {
        vec3 s = p + tbn * kernel[i] * radius;
        vec4 clip = proj * vec4(s, 1.0);
        vec2 suv = clip.xy / clip.w * 0.5 + 0.5;
        float scene = texture(normal_depth, suv).w;
        float range = smoothstep(0.0, 1.0, radius / max(abs(-s.z - scene), 1e-4));
        occlusion += (scene > 0.0 && scene < -s.z - 0.02 * radius) ? range : 0.0;
    }
    float fade = smoothstep(max_depth, max_depth * 0.7, nd.w);
    out_ao = 1.0 - fade * occlusion / float(SSAO_SAMPLES);
}
