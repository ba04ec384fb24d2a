// Geometry pass of solid parts: the G-buffer's normal with the coat code PART_CODE + the index
// of the part's paint in the frame's palette (not the tunnel surface; see common.glsl); the
// shading pass looks the paint (albedo, specular) up in the palette by that code.
#include "common.glsl"

in vec3 v_normal;
flat in float v_paint;

out vec4 out_gbuffer;

void main() {
    vec3 n = normalize(v_normal);
    out_gbuffer = vec4(octahedron_encode(gl_FrontFacing ? n : -n), code_encode(PART_CODE + v_paint));
}
