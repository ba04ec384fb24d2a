// One triangle covering the viewport; no vertex buffer (positions from gl_VertexID).
// v_ray: the world-space step from the eye per metre of view depth through this pixel, for
// the passes that rebuild positions from the depth buffer (world = eye + z * v_ray). It is an
// affine function of the screen position, so interpolating it is exact, and it saves those
// passes a matrix product and two divisions per pixel (proj_info and inv_view as in
// common.glsl's view_position; the other passes leave it out).
uniform vec4 proj_info;
uniform mat4 inv_view;

out vec2 v_uv;
out vec3 v_ray;

void main() {
    vec2 corner = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    v_uv = corner;
    v_ray = mat3(inv_view) * vec3((corner * 2.0 - 1.0 + proj_info.zw) / proj_info.xy, -1.0);
    gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}
