// Screen-space ambient occlusion (hemisphere samples around the normal) at reduced size (a
// sixteenth of the pixels by default): the ambient term it darkens is small next to the lamps
// and changes slowly across the screen. The target (RGBA16F) keeps the occlusion (r, 1 = open),
// the linear depth of the pixel it was computed for (g, 0 = sky) and the variance-shadow
// visibility of the first two shadow slots (b, a; QUARTER_SHADOWS of them, soft enough for a
// quarter size); a second target (R8) whether a geometric edge (a silhouette or a crease) runs
// through this texel (1 = edge): the second difference of the inverse depth to the four
// neighbouring texels, which is zero across any plane, tells (the anti-aliasing pass works on
// those edges only). The lighting pass blurs occlusion and shadows depth-aware, which also
// evens out the per-pixel kernel rotation.
// SSAO_SAMPLES = 0 (SSAO switched off) leaves it open everywhere.
#include "common.glsl"

#ifndef SSAO_SAMPLES
#define SSAO_SAMPLES 12
#endif
#ifndef QUARTER_SHADOWS
#define QUARTER_SHADOWS 0
#endif
#define MAX_SHADOWED 4  // renderer.MAX_SHADOWED
#include "shadow.glsl"

uniform sampler2D gbuffer;
uniform sampler2D depth;
uniform vec2 target_texel;           // 1 / this target's size
uniform vec4 proj_info;
uniform vec2 depth_info;
uniform mat3 view_rotation;          // world -> view, for normals
uniform mat4 inv_view;
#if SSAO_SAMPLES > 0
uniform vec3 kernel[SSAO_SAMPLES];   // hemisphere offsets (z up), length <= 1
#endif
uniform float radius;                // metres
uniform float max_depth;             // beyond this the occlusion fades out (m)
uniform float edge_curvature;        // relative second difference of 1 / depth that makes an edge

in vec2 v_uv;
in vec3 v_ray;  // world step per metre of view depth (fullscreen_vs.glsl)
layout(location = 0) out vec4 out_occlusion;
layout(location = 1) out float out_edge;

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
    float ao = 1.0;
    if (d < 1.0 && z < max_depth) {
        vec3 p = view_position(v_uv, z, proj_info);
        ao = ambient_occlusion(p, octahedron_decode(texture(gbuffer, v_uv).xy));
    }
    // geometric edge: inverse depth (linear in screen space across a plane) bends; the far
    // plane (sky) reads as an inverse depth of about zero, so silhouettes on it count too
    vec2 texel = target_texel;
    float inv = 1.0 / z;
    float left = 1.0 / linear_depth(texture(depth, v_uv - vec2(texel.x, 0.0)).r, depth_info);
    float right = 1.0 / linear_depth(texture(depth, v_uv + vec2(texel.x, 0.0)).r, depth_info);
    float down = 1.0 / linear_depth(texture(depth, v_uv - vec2(0.0, texel.y)).r, depth_info);
    float up = 1.0 / linear_depth(texture(depth, v_uv + vec2(0.0, texel.y)).r, depth_info);
    float bend = max(abs(left + right - 2.0 * inv), abs(down + up - 2.0 * inv));
    float edge = bend > edge_curvature * inv ? 1.0 : 0.0;
    // the visibility of the first (at most two) shadow slots: soft, so a quarter size will do;
    // the lighting pass blurs it with the occlusion
    vec3 world = inv_view[3].xyz + v_ray * z;
    vec2 shadowed = vec2(1.0);
#if QUARTER_SHADOWS > 0
    shadowed.x = visibility(0, world);
#endif
#if QUARTER_SHADOWS > 1
    shadowed.y = visibility(1, world);
#endif
    out_occlusion = vec4(ao, d < 1.0 ? z : 0.0, shadowed);
    out_edge = edge;
}
