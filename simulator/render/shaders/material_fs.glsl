// Material pass (full screen, once per pixel): resolves the G-buffer's albedo + specular and
// the shading normal. Tunnel surface: triplanar rock blended into sprayed concrete by cover,
// bump relief from the textures' height channel (screen-space derivatives, no tangents), and
// the thickness overlay. Parts pass their paint through.
#include "common.glsl"

uniform sampler2D geometry_normal_depth;
uniform sampler2D material;
uniform sampler2D material_tex;  // rock tone, rock height, concrete tone, concrete height
uniform vec3 rock_tint;
uniform vec3 concrete_tint;
uniform vec4 proj_info;
uniform mat4 inv_view;
uniform float texture_scale;     // texture repeats per metre
uniform float tolerance;         // fraction above target still counted as on target
uniform float overlay_strength;  // 0 = no overlay, 1 = flat overlay colour
uniform int overlay_assessed_only;

in vec2 v_uv;
layout(location = 0) out vec4 out_normal_depth;
layout(location = 1) out vec4 out_albedo_spec;

// Three planes, one fetch each (both materials are packed in one texture). No branches, so
// the hardware's own derivatives choose the mip level.
vec4 triplanar(vec3 p, vec3 w) {
    return texture(material_tex, p.yz) * w.x + texture(material_tex, p.xz) * w.y
         + texture(material_tex, p.xy) * w.z;
}

void main() {
    vec4 nd = texture(geometry_normal_depth, v_uv);
    vec4 m = texture(material, v_uv);
    bool surface = nd.w > 0.0 && m.a < 0.5;
    vec3 n = nd.xyz;
    vec3 world = (inv_view * vec4(view_position(v_uv, max(nd.w, 1e-3), proj_info), 1.0)).xyz;
    vec3 dpdx = dFdx(world);
    vec3 dpdy = dFdy(world);
    float cover = m.g;
    vec3 w = abs(n);
    w = w * w;
    w *= w;
    w /= max(w.x + w.y + w.z, 1e-6);
    vec4 tex = triplanar(world * texture_scale, w);
    float height = mix(tex.g * 0.04, tex.a * 0.012, cover);  // relief depth, metres
    vec2 dh = vec2(dFdx(height), dFdy(height));
    // across silhouettes the neighbouring pixel is another surface: keep the plain normal there
    bool smooth_here = abs(dFdx(nd.w)) + abs(dFdy(nd.w)) < 0.05 * nd.w;
    if (!surface) {
        out_normal_depth = nd;
        out_albedo_spec = vec4(m.rgb, max((m.a - 0.5) * 2.0, 0.0));
        return;
    }
    vec3 albedo = srgb_to_linear(mix(tex.r * rock_tint, tex.b * concrete_tint, cover));
    vec3 r1 = cross(dpdy, n);
    vec3 r2 = cross(n, dpdx);
    float det = dot(dpdx, r1);
    vec3 bumped = abs(det) * n - sign(det) * (dh.x * r1 + dh.y * r2);
    n = (smooth_here && dot(bumped, bumped) > 1e-20) ? normalize(bumped) : n;

    if (overlay_strength > 0.0 && (overlay_assessed_only == 0 || m.b > 0.5)) {
        vec3 overlay = srgb_to_linear(thickness_colour(m.r * 2.0, tolerance));
        // bare rock gets a lighter wash so the rock stays readable; sprayed areas the full colour
        albedo = mix(albedo, overlay, overlay_strength * (0.35 + 0.65 * clamp(m.r * 8.0, 0.0, 1.0)));
    }
    out_normal_depth = vec4(n, nd.w);
    out_albedo_spec = vec4(albedo, mix(0.06, 0.3, cover));  // fresh shotcrete is wet, shinier
}
