// Shading pass (full screen, once per pixel): the material, the light summed at reduced size
// (light_fs.glsl) and the tone mapping in one. Tunnel surface: triplanar rock blended into
// sprayed concrete by cover, bump relief from the textures' height channel (screen-space
// derivatives, no tangents) and the thickness overlay; parts take their paint from the
// frame's palette (a uniform array: cheaper than a full-size texture read per pixel). The diffuse
// light times the albedo plus the specular light times the specular strength, upsampled
// depth-aware, the relief's shading, and dust haze with depth, in HDR, tone-mapped to display
// colour (RGBA8); alpha is the display luma, for the AA pass.
#include "common.glsl"

uniform sampler2D gbuffer;       // encoded normal (rg), coat code (ba): see common.glsl
uniform sampler2D depth;
uniform sampler2D light_tex;     // reduced size: diffuse light (rgb), specular luminance (a)
uniform vec4 part_paint[int(PART_PAINTS)];  // the frame's part paints: albedo (rgb), specular (a)
uniform sampler2D material_tex;  // rock tone, rock height, concrete tone, concrete height
uniform vec4 proj_info;
uniform vec2 depth_info;
uniform mat4 inv_view;
uniform vec3 key_light;          // position of the brightest light in view (m): lights the relief
uniform float exposure;
uniform vec4 sky;                // tone-mapped haze colour and its luma, where nothing was drawn

uniform vec3 rock_tint;
uniform vec3 concrete_tint;
uniform float texture_scale;     // texture repeats per metre
uniform float full_cover_m;      // thickness at which the rock no longer shows through
uniform float target_m;          // target thickness (overlay green)
uniform float tolerance;         // fraction above target still counted as on target
uniform float overlay_strength;  // 0 = no overlay, 1 = flat overlay colour
// OVERLAY (compile-time): the thickness overlay is drawn; ASSESSED_ONLY: the "thin" colour
// only over the assessed region, elsewhere concrete alone is coloured (a software rasteriser
// runs both sides of a branch: one program each)
#ifndef OVERLAY
#define OVERLAY 0
#endif
#ifndef ASSESSED_ONLY
#define ASSESSED_ONLY 1
#endif

uniform vec3 haze_colour;
uniform float haze_density;  // 1/m

in vec2 v_uv;
in vec3 v_ray;  // world step per metre of view depth (fullscreen_vs.glsl)
out vec4 out_colour;

// Triplanar mapping on the two planes that face the normal most, one fetch each (both
// materials are packed in one texture): with weights to the fourth power the third plane adds
// at most a few per cent, only where three planes meet. No branches, so the hardware's own
// derivatives choose the mip level (explicit gradients cost far more); where the dropped plane
// changes, the second fetch's derivatives jump, but its weight there is small.
vec4 triplanar(vec3 p, vec3 w) {
    bool drop_x = w.x <= w.y && w.x <= w.z;
    bool drop_y = !drop_x && w.y <= w.z;
    bool keep_z = drop_x || drop_y;
    vec2 first = drop_x ? p.xz : p.yz;
    vec2 second = keep_z ? p.xy : p.xz;
    float w1 = drop_x ? w.y : w.x;
    float w2 = keep_z ? w.z : w.y;
    return (texture(material_tex, first) * w1 + texture(material_tex, second) * w2) / (w1 + w2);
}

void main() {
    float d = texture(depth, v_uv).r;
    float z = linear_depth(d, depth_info);
    vec4 g = texture(gbuffer, v_uv);
    vec3 n = octahedron_decode(g.xy);
    float code = code_decode(g.zw);
    vec3 world = inv_view[3].xyz + v_ray * z;
    // the surface's material is worked out for every pixel (its screen-space derivatives need
    // the neighbours); a part's pixel then takes its paint instead
    bool assessed = code >= 32768.0;
    float thickness = (assessed ? code - 32768.0 : code) * (COAT_MAX_M / 32766.0);
    float cover = smoothstep(0.0, full_cover_m, thickness);
    vec3 w = abs(n);
    w = w * w;
    w *= w;
    vec4 tex = triplanar(world * texture_scale, w);
    float height = mix(tex.g * 0.04, tex.a * 0.012, cover);  // relief depth, metres
    vec2 dh = vec2(dFdx(height), dFdy(height));
    vec3 dpdx = dFdx(world);
    vec3 dpdy = dFdy(world);
    // across silhouettes the neighbouring pixel is another surface: keep the plain normal there
    bool smooth_here = abs(dFdx(z)) + abs(dFdy(z)) < 0.05 * z;
    vec4 as;
    float relief = 1.0;
    if (code >= PART_CODE && !assessed) {
        as = part_paint[int(min(code - PART_CODE, PART_PAINTS - 1.0))];
    } else {
        vec3 albedo = srgb_to_linear(mix(tex.r * rock_tint, tex.b * concrete_tint, cover));
        vec3 r1 = cross(dpdy, n);
        vec3 r2 = cross(n, dpdx);
        float det = dot(dpdx, r1);
        vec3 bumped = abs(det) * n - sign(det) * (dh.x * r1 + dh.y * r2);
        // the light was summed on the plain normal: the relief shades it as seen from the key light
        vec3 to_key = key_light - world;
        float plain = dot(n, to_key);
        float tilted = dot(bumped, to_key) * inversesqrt(max(dot(bumped, bumped), 1e-20));
        // (held within half and one and a half: the other lights come from elsewhere)
        relief = smooth_here && plain > 0.0 ? clamp(tilted / plain, 0.5, 1.5) : 1.0;
#if OVERLAY
        float ratio = clamp(thickness / (2.0 * target_m), 0.0, 1.0);
        vec3 overlay = srgb_to_linear(thickness_colour(ratio * 2.0, tolerance));
        // bare rock gets a lighter wash so the rock stays readable; sprayed areas the full colour
        float wash = overlay_strength * (0.35 + 0.65 * clamp(ratio * 8.0, 0.0, 1.0));
#if ASSESSED_ONLY
        // outside the assessed region nothing is judged: bare rock keeps its own colour (no
        // "thin" wash) and concrete fades in from the half-way colour as it builds up
        // (overlays.overlay_colour is the same on the CPU, for the legend)
        vec3 unjudged = srgb_to_linear(thickness_colour(max(ratio * 2.0, 0.5), tolerance));
        overlay = assessed ? overlay : unjudged;
        wash = assessed ? wash : overlay_strength * clamp(ratio * 4.0, 0.0, 1.0);
#endif
        albedo = mix(albedo, overlay, wash);
#endif
        as = vec4(albedo, mix(0.06, 0.3, cover));  // fresh shotcrete is wet, shinier
    }
    // the light upsampled by one bilinear tap; the specular takes the diffuse light's colour
    vec4 light = texture(light_tex, v_uv);
    vec3 specular = light.rgb * (light.a / max(luminance(light.rgb), 1e-6));
    vec3 colour = as.rgb * light.rgb * relief + as.a * specular;
    float haze = 1.0 - exp(-haze_density * z);
    colour = mix(colour, haze_colour, haze);
    vec3 shown = tone_map(colour, exposure);
    out_colour = d < 1.0 ? vec4(shown, luminance(shown)) : sky;
}
