// Geometry pass of the tunnel surface: only what the material pass needs, per pixel. On a
// software rasteriser millions of small triangles shade many pixels more than once, so the
// texturing is left to the full-screen material pass, which shades each pixel exactly once.
// Material target (RGBA8) for the surface: r = thickness / target / 2 (the overlay ratio),
// g = concrete cover (0 bare rock .. 1 fully covered), b = 1 inside the assessed region,
// a = SURFACE_TAG (parts write a >= 0.5; see part_fs.glsl).
uniform float full_cover_m;      // thickness at which the rock no longer shows through
uniform float target_m;          // target thickness (overlay green)

in vec3 v_normal;
in float v_coat;

layout(location = 0) out vec4 out_normal_depth;
layout(location = 1) out vec4 out_material;

void main() {
    bool assessed = v_coat >= -0.5;
    float thickness = assessed ? v_coat : -1.0 - v_coat;
    vec3 n = normalize(v_normal);
    out_normal_depth = vec4(gl_FrontFacing ? n : -n, 1.0 / gl_FragCoord.w);  // 1/w = view depth
    out_material = vec4(clamp(thickness / (2.0 * target_m), 0.0, 1.0),
                        smoothstep(0.0, full_cover_m, thickness), assessed ? 1.0 : 0.0, 0.25);
}
