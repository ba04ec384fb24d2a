// Geometry pass of the tunnel surface: only what the shading pass needs, per pixel. On a
// software rasteriser millions of small triangles shade many pixels more than once, so the
// texturing is left to the full-screen shading pass, which shades each pixel exactly once.
// Writes the RGBA8 G-buffer (common.glsl): the normal facing the eye and the coat code.
// Linear depth comes from the depth buffer.
#include "common.glsl"

in vec4 v_normal_coat;   // normal, then thickness (m) inside the assessed region, -1 - thickness outside

out vec4 out_gbuffer;

void main() {
    vec3 n = v_normal_coat.xyz;  // not normalised: the octahedral encoding divides by |n|₁ anyway
    float coat = v_normal_coat.w;
    bool assessed = coat >= -0.5;
    float thickness = assessed ? coat : -1.0 - coat;
    float code = (assessed ? 32768.0 : 0.0) + min(floor(max(thickness, 0.0) * (32766.0 / COAT_MAX_M) + 0.5), PART_CODE - 1.0);
    out_gbuffer = vec4(octahedron_encode(gl_FrontFacing ? n : -n), code_encode(code));
}
