// Geometry pass of solid parts: the G-buffer's normal with the coat code PART_CODE (not the
// tunnel surface; see common.glsl), and the paint target: albedo (rgb) and specular (a). The paint target is
// attached only while parts are drawn; the shading pass reads it where the code says part.
#include "common.glsl"

in vec3 v_normal;
in vec4 v_colour;

layout(location = 0) out vec4 out_gbuffer;
layout(location = 1) out vec4 out_paint;

void main() {
    vec3 n = normalize(v_normal);
    out_gbuffer = vec4(octahedron_encode(gl_FrontFacing ? n : -n), code_encode(PART_CODE));
    out_paint = v_colour;
}
