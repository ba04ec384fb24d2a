// Geometry pass of solid parts: flat painted material. Material target: albedo (rgb) and
// a = 0.5 + specular / 2, which tells the material pass this pixel is not the tunnel surface.
in vec3 v_normal;
in vec4 v_colour;

layout(location = 0) out vec4 out_normal_depth;
layout(location = 1) out vec4 out_material;

void main() {
    vec3 n = normalize(v_normal);
    out_normal_depth = vec4(gl_FrontFacing ? n : -n, 1.0 / gl_FragCoord.w);  // 1/w = view depth
    out_material = vec4(v_colour.rgb, 0.5 + 0.5 * v_colour.a);
}
