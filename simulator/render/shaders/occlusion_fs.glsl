// Occlusion at reduced size: screen-space ambient occlusion (hemisphere samples around the
// normal) and the variance-shadow visibility of each shadow-casting light. The first target
// (RGBA16F) keeps the ambient occlusion (r), the linear depth of the pixel it was computed for
// (g) and the visibility of shadow slots 0 and 1 (b, a); the second (RG8) that of slots 2 and 3.
// The shading pass blurs and upsamples them with that depth, depth-aware, and soft particles
// read it. Soft shadows and occlusion vary slowly across the screen, so a quarter of the pixels
// carry them.
// SSAO_SAMPLES = 0 (SSAO switched off) skips the ambient occlusion; SHADOWS (compile-time, one
// program per count) is the number of shadow slots in use.
#include "common.glsl"

#ifndef SSAO_SAMPLES
#define SSAO_SAMPLES 12
#endif

#ifndef SHADOWS
#define SHADOWS 0
#endif
#define MAX_SHADOWED 4  // renderer.MAX_SHADOWED

uniform sampler2D gbuffer;
uniform sampler2D depth;
uniform sampler2D shadow_atlas;
uniform mat4 inv_view;
uniform vec3 shadow_light_pos[MAX_SHADOWED];
uniform float shadow_range[MAX_SHADOWED];     // m
uniform mat4 shadow_view_proj[MAX_SHADOWED];
uniform vec4 shadow_rect[MAX_SHADOWED];       // atlas uv offset (xy) and size (zw)
uniform vec4 proj_info;
uniform vec2 depth_info;
uniform mat3 view_rotation;          // world -> view, for normals
#if SSAO_SAMPLES > 0
uniform vec3 kernel[SSAO_SAMPLES];   // hemisphere offsets (z up), length <= 1
#endif
uniform float radius;                // metres
uniform float max_depth;             // beyond this the occlusion fades out (m)

in vec2 v_uv;
layout(location = 0) out vec4 out_occlusion;
layout(location = 1) out vec2 out_more_shadow;

// Variance-shadow visibility (0..1) of world point ``world`` for shadow slot ``slot``.
float visibility(int slot, vec3 world) {
    vec4 clip = shadow_view_proj[slot] * vec4(world, 1.0);
    vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
    if (clip.w <= 0.0 || any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) return 1.0;
    vec2 moments = texture(shadow_atlas, shadow_rect[slot].xy + uv * shadow_rect[slot].zw).xy;
    float d = length(world - shadow_light_pos[slot]) / shadow_range[slot] - 0.002;
    if (d <= moments.x) return 1.0;
    float variance = max(moments.y - moments.x * moments.x, 2e-6);
    float delta = d - moments.x;
    float p = variance / (variance + delta * delta);
    return smoothstep(0.25, 1.0, p);  // cut the light-bleeding tail of Chebyshev's bound
}

// Ambient occlusion (1 = open) at view-space point p (m) with world normal world_normal.
float ambient_occlusion(vec3 p, vec3 world_normal) {
#if SSAO_SAMPLES > 0
    vec3 n = normalize(view_rotation * world_normal);
    // interleaved gradient noise rotates the kernel per pixel; the shading pass's blur evens it out
    float angle = 6.2831853 * fract(52.9829189 * fract(dot(gl_FragCoord.xy, vec2(0.06711056, 0.00583715))));
    vec3 random = vec3(cos(angle), sin(angle), 0.0);
    vec3 t = normalize(random - n * dot(random, n) + vec3(1e-4, 0.0, 0.0));
    vec3 b = cross(n, t);
    mat3 tbn = mat3(t, b, n);
    float occlusion = 0.0;
    for (int i = 0; i < SSAO_SAMPLES; ++i) {
        vec3 s = p + tbn * (kernel[i] * radius);
        // the inverse of view_position(): a perspective projection needs no full matrix
        vec2 suv = (s.xy * proj_info.xy / -s.z - proj_info.zw) * 0.5 + 0.5;
        float sd = texture(depth, suv).r;
        float scene = linear_depth(sd, depth_info);
        float range = clamp(radius / max(abs(-s.z - scene), 1e-4), 0.0, 1.0);
        occlusion += (sd < 1.0 && scene < -s.z - 0.02 * radius) ? range * range * (3.0 - 2.0 * range) : 0.0;
    }
    float fade = smoothstep(max_depth, max_depth * 0.7, -p.z);
    return 1.0 - fade * occlusion / float(SSAO_SAMPLES);
#else
    return 1.0;
#endif
}

void main() {
    float d = texture(depth, v_uv).r;
    float z = linear_depth(d, depth_info);
    vec4 shadow = vec4(1.0);
    float ao = 1.0;
    if (d < 1.0) {
        vec3 p = view_position(v_uv, z, proj_info);
        vec3 world = (inv_view * vec4(p, 1.0)).xyz;
        // one slot at a time: an output indexed in a loop is mis-compiled by some drivers
#if SHADOWS > 0
        shadow.x = visibility(0, world);
#endif
#if SHADOWS > 1
        shadow.y = visibility(1, world);
#endif
#if SHADOWS > 2
        shadow.z = visibility(2, world);
#endif
#if SHADOWS > 3
        shadow.w = visibility(3, world);
#endif
        if (z < max_depth) ao = ambient_occlusion(p, octahedron_decode(texture(gbuffer, v_uv).xy));
    }
    out_occlusion = vec4(ao, d < 1.0 ? z : 0.0, shadow.xy);
    out_more_shadow = shadow.zw;
}
