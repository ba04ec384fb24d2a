// Deferred lighting into the HDR target: spot lights (boom and tunnel lights) with variance
// shadows, diffuse + Blinn-Phong specular, ambient occluded by SSAO, and dust haze with depth.
#include "common.glsl"

#ifndef MAX_LIGHTS
#define MAX_LIGHTS 8
#endif

uniform sampler2D normal_depth;
uniform sampler2D albedo_spec;
uniform sampler2D ao;
uniform sampler2D shadow_atlas;
uniform vec4 proj_info;
uniform mat4 inv_view;
uniform vec3 eye;

uniform int light_count;
uniform int shadow_count;             // lights 0 .. shadow_count-1 cast shadows
uniform vec3 light_pos[MAX_LIGHTS];
uniform vec3 light_dir[MAX_LIGHTS];
uniform vec3 light_colour[MAX_LIGHTS];    // linear rgb times intensity
uniform vec4 light_cone[MAX_LIGHTS];      // cos outer, cos inner, range (m), shadow slot
uniform mat4 shadow_view_proj[MAX_LIGHTS];
uniform vec4 shadow_rect[MAX_LIGHTS];     // atlas uv offset (xy) and size (zw)

uniform vec3 ambient;
uniform vec3 haze_colour;
uniform float haze_density;  // 1/m

in vec2 v_uv;
out vec4 out_colour;

float visibility(int tile, vec3 world, float dist, float range) {
    vec4 clip = shadow_view_proj[tile] * vec4(world, 1.0);
    vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
    if (clip.w <= 0.0 || any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) return 1.0;
    vec2 moments = texture(shadow_atlas, shadow_rect[tile].xy + uv * shadow_rect[tile].zw).xy;
    float d = dist / range - 0.002;
    if (d <= moments.x) return 1.0;
    float variance = max(moments.y - moments.x * moments.x, 2e-6);
    float delta = d - moments.x;
    float p = variance / (variance + delta * delta);
    return smoothstep(0.25, 1.0, p);  // cut the light-bleeding tail of Chebyshev's bound
}

vec3 shade(int i, vec3 world, vec3 n, vec3 to_eye, vec4 as, bool shadowed) {
    vec3 to_light = light_pos[i] - world;
    float dist2 = dot(to_light, to_light);
    vec4 cone = light_cone[i];
    float dist = sqrt(dist2);
    vec3 l = to_light / dist;
    float spot = smoothstep(cone.x, cone.y, dot(-l, light_dir[i]));
    float lambert = max(dot(n, l), 0.0);
    float r2 = dist2 / (cone.z * cone.z);
    float window = max(1.0 - r2 * r2, 0.0);
    float amount = spot * lambert * window * window / (dist2 + 1.0);
    if (shadowed && amount > 0.0) amount *= visibility(int(cone.w), world, dist, cone.z);
    vec3 h = normalize(l + to_eye);
    float specular = as.a * exp2(40.0 * log2(max(dot(n, h), 1e-4)));
    return (as.rgb + specular) * light_colour[i] * amount;
}

void main() {
    vec4 nd = texture(normal_depth, v_uv);
    if (nd.w <= 0.0) {
        out_colour = vec4(haze_colour, 1.0);
        return;
    }
    vec4 as = texture(albedo_spec, v_uv);
    vec3 n = normalize(nd.xyz);
    vec3 world = (inv_view * vec4(view_position(v_uv, nd.w, proj_info), 1.0)).xyz;
    vec3 to_eye = normalize(eye - world);
    vec3 colour = as.rgb * ambient * texture(ao, v_uv).r;
    // shadow casters come first; two loops keep the control flow the same for every pixel
    for (int i = 0; i < shadow_count; ++i) colour += shade(i, world, n, to_eye, as, true);
    for (int i = shadow_count; i < light_count; ++i) colour += shade(i, world, n, to_eye, as, false);
    float haze = 1.0 - exp(-haze_density * nd.w);
    out_colour = vec4(mix(colour, haze_colour, haze), 1.0);
}
