// Lighting at reduced size (a quarter of the pixels): the spot lights (boom and tunnel lights)
// with the variance-shadow visibility of the shadow casters, diffuse + Blinn-Phong specular, on
// the G-buffer's geometric normal, and the ambient light times the ambient occlusion, blurred
// here depth-aware (four bilinear taps over 4x4 occlusion texels, which evens out the SSAO
// kernel rotation; taps from a much nearer or farther surface are dropped). The light does not
// depend on the material, so it is summed without it: the shading pass multiplies the diffuse
// sum by the albedo and the specular sum by the specular strength of each full-size pixel,
// upsampling depth-aware. Soft shadows and spot cones change slowly across the screen.
// Target (RGBA16F): diffuse light (rgb; ambient times occlusion included) and the specular
// light's luminance (a): one texture for the shading pass to read, which tints the specular
// with the diffuse light's colour (the same lamps, so nearly the same colour).
// LIGHTS and SHADOWS (compile-time, one program per pair): lights 0 .. LIGHTS-1 are evaluated,
// the first SHADOWS of them with shadow slots 0 .. SHADOWS-1. A software rasteriser evaluates
// both sides of every branch, so lights that are not there must not be in the program at all.
#include "common.glsl"

#ifndef LIGHTS
#define LIGHTS 0
#endif
#ifndef SHADOWS
#define SHADOWS 0
#endif
#define MAX_LIGHTS 8  // renderer.MAX_LIGHTS
#define MAX_SHADOWED 4  // renderer.MAX_SHADOWED
#ifndef QUARTER_SHADOWS
#define QUARTER_SHADOWS 0
#endif
#include "shadow.glsl"

uniform sampler2D occlusion_tex;  // reduced size: ambient occlusion (r), linear depth (g),
                                  // visibility of shadow slots 0 and 1 (b, a)
uniform sampler2D depth;
uniform sampler2D gbuffer;        // encoded normal (rg)
uniform vec4 proj_info;
uniform vec2 depth_info;
uniform mat4 inv_view;
uniform vec3 eye;
uniform vec3 ambient;
uniform vec3 part_bounce;  // the light the lamp-lit rock around sends back onto the robot
uniform vec3 light_pos[MAX_LIGHTS];
uniform vec3 light_dir[MAX_LIGHTS];
uniform vec3 light_colour[MAX_LIGHTS];    // linear rgb times intensity
uniform vec3 light_cone[MAX_LIGHTS];      // cos outer, 1 / (cos inner - cos outer), 1 / range² (1/m²)

in vec2 v_uv;
in vec3 v_ray;  // world step per metre of view depth (fullscreen_vs.glsl)
out vec4 out_light;

// Light i at world point ``world`` with normal n: adds its diffuse and specular light.
// visibility : its shadow factor (1 for lights without shadows). The cone's constants come
// ready-made: one division per light.
void shade(int i, vec3 world, vec3 n, vec3 to_eye, float visibility, inout vec3 diffuse,
           inout vec3 specular) {
    vec3 to_light = light_pos[i] - world;
    float dist2 = dot(to_light, to_light);
    vec3 cone = light_cone[i];
    float r2 = min(dist2 * cone.z, 1.0);
    float along = -dot(to_light, light_dir[i]);  // distance from the light along its axis, m
    float facing = max(dot(n, to_light), 0.0);
    float inv = inversesqrt(dist2);
    float t = along > 0.0 ? clamp((along * inv - cone.x) * cone.y, 0.0, 1.0) : 0.0;
    float spot = t * t * (3.0 - 2.0 * t);  // smoothstep from the outer to the inner edge
    float window = 1.0 - r2 * r2;
    vec3 light = light_colour[i] * (spot * facing * inv * window * window / (dist2 + 1.0) * visibility);
    vec3 h = to_light * inv + to_eye;
    // Blinn-Phong exponent 40 by squaring: c^32 * c^8
    float c = max(dot(n, h), 0.0) * inversesqrt(max(dot(h, h), 1e-8));
    float c2 = c * c;
    float c8 = c2 * c2;
    c8 *= c8;
    float c32 = c8 * c8;
    c32 *= c32;
    diffuse += light;
    specular += light * (c32 * c8);
}

void main() {
    float d = texture(depth, v_uv).r;
    float z = linear_depth(d, depth_info);
    vec2 texel = 1.0 / vec2(textureSize(occlusion_tex, 0));
    float ao = 0.0;
    vec2 shadowed = vec2(0.0);  // the quarter-size shadow visibility, blurred the same way
    vec2 any_shadowed = vec2(0.0);
    float weight = 1e-4;
    for (int i = 0; i < 4; ++i) {
        vec4 s = texture(occlusion_tex, v_uv + (vec2(i & 1, i >> 1) * 2.0 - 1.0) * texel);
        float w = abs(s.g - z) < 0.1 * z ? 1.0 : 0.0;
        ao += s.r * w;
        shadowed += s.ba * w;
        any_shadowed += s.ba;
        weight += w;
    }
    // no tap on the same surface (a thin sliver): leave it open, and take the taps' mean shadow
    ao = weight < 0.5 ? 1.0 : ao / weight;
    shadowed = weight < 0.5 ? any_shadowed * 0.25 : shadowed / weight;
    vec4 g = texture(gbuffer, v_uv);
    vec3 n = octahedron_decode(g.xy);
    float code = code_decode(g.zw);
    vec3 world = inv_view[3].xyz + v_ray * z;
    vec3 to_eye = normalize(eye - world);
    vec3 diffuse = ambient * ao;
    // A robot part also gets the light the rock reflects onto it from all round (most from
    // above: the lit crown and walls, least from the floor under it). Without it, a face that
    // no lamp's cone reaches (the boom's own lamps point away from it) has the tunnel's dim
    // ambient alone and shows black.
    diffuse += (code >= PART_CODE && code < 32768.0) ? part_bounce * ((0.6 + 0.4 * n.z) * ao) : vec3(0.0);
    vec3 specular = vec3(0.0);
    // Shadow casters come first, light i in shadow slot i. The lights are unrolled: with
    // constant indices a software rasteriser loads each uniform once instead of per pixel.
    // (slots below QUARTER_SHADOWS come from the occlusion pass, the others are looked up here)
#define SHADOW(k) (k < QUARTER_SHADOWS ? shadowed[min(k, 1)] : k < SHADOWS ? visibility(min(k, MAX_SHADOWED - 1), world) : 1.0)
#define LIGHT(k) if (k < LIGHTS) shade(k, world, n, to_eye, SHADOW(k), diffuse, specular);
    LIGHT(0) LIGHT(1) LIGHT(2) LIGHT(3) LIGHT(4) LIGHT(5) LIGHT(6) LIGHT(7)
    bool sky = d >= 1.0;
    out_light = sky ? vec4(0.0) : vec4(diffuse, luminance(specular));
}
