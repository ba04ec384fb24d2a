// Geometry pass of the tunnel surface: only what the shading pass needs, per pixel. On a
// software rasteriser millions of small triangles shade many pixels more than once, so the
// texturing is left to the full-screen shading pass, which shades each pixel exactly once.
// G-buffer (RGBA16F): the normal facing the eye (xyz) and the coat code (w): thickness (m)
// inside the assessed region, -1 - thickness outside it. Parts write PART_CODE there instead
// (part_fs.glsl). Linear depth comes from the depth buffer.
in vec4 v_normal_coat;

out vec4 out_gbuffer;

void main() {
    vec3 n = v_normal_coat.xyz;
    out_gbuffer = vec4(gl_FrontFacing ? n : -n, v_normal_coat.w);
}
