// Shading pass (full screen, once per pixel): the material and the lighting in one. Tunnel
// surface: triplanar rock blended into sprayed concrete by cover, bump relief
// from the textures' height channel (screen-space derivatives, no tangents) and the thickness
// overlay; parts take their paint. Then the spot lights (boom and tunnel lights) with variance
// shadows, diffuse + Blinn-Phong specular, ambient times the occlusion (both blurred at reduced
// size, upsampled here depth-aware) and dust haze with depth, accumulated in HDR and tone-mapped to display
// colour (RGBA8); alpha is the display luma, for the AA pass.
#include "common.glsl"

#define MAX_LIGHTS 8  // renderer.MAX_LIGHTS; the unrolled LIGHT(k) lines below match it

uniform sampler2D gbuffer;       // encoded normal (rg), coat code (ba): see common.glsl
uniform sampler2D depth;
uniform sampler2D paint;         // parts: albedo (rgb), specular (a)
uniform sampler2D occlusion_tex; // reduced size: ambient occlusion, linear depth, shadow slots 0, 1
uniform sampler2D more_shadow;   // reduced size: shadow slots 2, 3
uniform sampler2D material_tex;  // rock tone, rock height, concrete tone, concrete height
uniform vec4 proj_info;
uniform vec2 depth_info;
uniform mat4 inv_view;
uniform vec3 eye;
uniform float exposure;

uniform vec3 rock_tint;
uniform vec3 concrete_tint;
uniform float texture_scale;     // texture repeats per metre
uniform float full_cover_m;      // thickness at which the rock no longer shows through
uniform float target_m;          // target thickness (overlay green)
uniform float tolerance;         // fraction above target still counted as on target
uniform float overlay_strength;  // 0 = no overlay, 1 = flat overlay colour
uniform int overlay_assessed_only;

uniform int light_count;
uniform int shadow_count;             // lights 0 .. shadow_count-1 cast shadows
uniform vec3 light_pos[MAX_LIGHTS];
uniform vec3 light_dir[MAX_LIGHTS];
uniform vec3 light_colour[MAX_LIGHTS];    // linear rgb times intensity
uniform vec3 light_cone[MAX_LIGHTS];      // cos outer, 1 / (cos inner - cos outer), 1 / range² (1/m²)

uniform vec3 ambient;
uniform vec3 haze_colour;
uniform float haze_density;  // 1/m

in vec2 v_uv;
out vec4 out_colour;

// Three planes, one fetch each (both materials are packed in one texture). No branches, so
// the hardware's own derivatives choose the mip level (explicit gradients cost far more).
vec4 triplanar(vec3 p, vec3 w) {
    return texture(material_tex, p.yz) * w.x + texture(material_tex, p.xz) * w.y
         + texture(material_tex, p.xy) * w.z;
}

// Pixels out of a light's range, outside its cone or facing away (whole blocks of the screen
// for most lights) stop after a few multiplications. visibility : the light's shadow factor (1
// for lights without shadows). The cone's constants come ready-made: one division per light.
vec3 shade(int i, vec3 world, vec3 n, vec3 to_eye, vec4 as, float visibility) {
    vec3 to_light = light_pos[i] - world;
    float dist2 = dot(to_light, to_light);
    vec3 cone = light_cone[i];
    float r2 = dist2 * cone.z;
    float along = -dot(to_light, light_dir[i]);  // distance from the light along its axis, m
    float facing = dot(n, to_light);
    if (r2 >= 1.0 || along <= 0.0 || facing <= 0.0) return vec3(0.0);
    float inv = inversesqrt(dist2);
    float t = clamp((along * inv - cone.x) * cone.y, 0.0, 1.0);
    if (t <= 0.0) return vec3(0.0);
    float spot = t * t * (3.0 - 2.0 * t);  // smoothstep from the outer to the inner edge
    float window = 1.0 - r2 * r2;
    float amount = spot * facing * inv * window * window / (dist2 + 1.0) * visibility;
    vec3 h = to_light * inv + to_eye;
    // Blinn-Phong exponent 40 by squaring: c^32 * c^8
    float c = max(dot(n, h), 0.0) * inversesqrt(max(dot(h, h), 1e-8));
    float c2 = c * c;
    float c8 = c2 * c2;
    c8 *= c8;
    float c32 = c8 * c8;
    c32 *= c32;
    float specular = as.a * c32 * c8;
    return (as.rgb + specular) * light_colour[i] * amount;
}

// The reduced-size occlusion (blurred already) upsampled depth-aware: one bilinear tap where
// its depth agrees with this pixel's (all but the pixels along depth edges, skipped in blocks);
// along an edge, the nearest reduced texel instead when its depth is closer. Returns the
// ambient occlusion; ``shadow`` gets the visibility of shadow slots 0..3 (slots 2 and 3 are
// read only while in use).
float occlusion(float z, out vec4 shadow) {
    vec4 o = texture(occlusion_tex, v_uv);
    vec2 uv = v_uv;
    if (abs(o.g - z) > 0.05 * z) {
        vec2 size = vec2(textureSize(occlusion_tex, 0));
        vec2 nearest = (floor(v_uv * size) + 0.5) / size;
        vec4 n = textureLod(occlusion_tex, nearest, 0.0);
        if (abs(n.g - z) < abs(o.g - z)) {
            o = n;
            uv = nearest;
        }
    }
    shadow = vec4(o.ba, shadow_count > 2 ? texture(more_shadow, uv).rg : vec2(1.0));
    return o.r;
}

void main() {
    float d = texture(depth, v_uv).r;
    if (d >= 1.0) {
        vec3 sky = tone_map(haze_colour, exposure);
        out_colour = vec4(sky, luminance(sky));
        return;
    }
    float z = linear_depth(d, depth_info);
    vec4 g = texture(gbuffer, v_uv);
    vec3 n = octahedron_decode(g.xy);
    float code = code_decode(g.zw);
    vec3 world = (inv_view * vec4(view_position(v_uv, z, proj_info), 1.0)).xyz;
    // the surface's material is worked out for every pixel (its screen-space derivatives need
    // the neighbours); a part's pixel then takes its paint instead
    bool assessed = code >= 32768.0;
    float thickness = (assessed ? code - 32768.0 : code) * (COAT_MAX_M / 32766.0);
    float cover = smoothstep(0.0, full_cover_m, thickness);
    vec3 w = abs(n);
    w = w * w;
    w *= w;
    w /= w.x + w.y + w.z;
    vec4 tex = triplanar(world * texture_scale, w);
    float height = mix(tex.g * 0.04, tex.a * 0.012, cover);  // relief depth, metres
    vec2 dh = vec2(dFdx(height), dFdy(height));
    vec3 dpdx = dFdx(world);
    vec3 dpdy = dFdy(world);
    // across silhouettes the neighbouring pixel is another surface: keep the plain normal there
    bool smooth_here = abs(dFdx(z)) + abs(dFdy(z)) < 0.05 * z;
    vec4 as;
    if (code == PART_CODE) {
        as = texture(paint, v_uv);
    } else {
        vec3 albedo = srgb_to_linear(mix(tex.r * rock_tint, tex.b * concrete_tint, cover));
        vec3 r1 = cross(dpdy, n);
        vec3 r2 = cross(n, dpdx);
        float det = dot(dpdx, r1);
        vec3 bumped = abs(det) * n - sign(det) * (dh.x * r1 + dh.y * r2);
        n = (smooth_here && dot(bumped, bumped) > 1e-20) ? normalize(bumped) : n;
        if (overlay_strength > 0.0 && (overlay_assessed_only == 0 || assessed)) {
            float ratio = clamp(thickness / (2.0 * target_m), 0.0, 1.0);
            vec3 overlay = srgb_to_linear(thickness_colour(ratio * 2.0, tolerance));
            // bare rock gets a lighter wash so the rock stays readable; sprayed areas the full colour
            albedo = mix(albedo, overlay, overlay_strength * (0.35 + 0.65 * clamp(ratio * 8.0, 0.0, 1.0)));
        }
        as = vec4(albedo, mix(0.06, 0.3, cover));  // fresh shotcrete is wet, shinier
    }
    vec3 to_eye = normalize(eye - world);
    vec4 shadow;
    vec3 colour = as.rgb * ambient * occlusion(z, shadow);
    // Shadow casters come first, light i in shadow slot i. The lights are unrolled: with
    // constant indices a software rasteriser loads each uniform once instead of per pixel.
    float slot[MAX_LIGHTS] = float[MAX_LIGHTS](shadow.x, shadow.y, shadow.z, shadow.w, 1.0, 1.0, 1.0, 1.0);
#define LIGHT(k) if (k < light_count) colour += shade(k, world, n, to_eye, as, k < shadow_count ? slot[k] : 1.0);
    LIGHT(0) LIGHT(1) LIGHT(2) LIGHT(3) LIGHT(4) LIGHT(5) LIGHT(6) LIGHT(7)
    float haze = 1.0 - exp(-haze_density * z);
    colour = mix(colour, haze_colour, haze);
    vec3 shown = tone_map(colour, exposure);
    out_colour = vec4(shown, luminance(shown));
}
