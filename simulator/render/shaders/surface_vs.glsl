// Tunnel surface into the G-buffer: current normal and the coat code (see surface_gpu.py). The
// world position is not passed on: later passes rebuild it from the depth buffer, which keeps
// the per-triangle interpolation set-up as small as the bare pass's (it dominates on a software
// rasteriser with millions of triangles).
uniform mat4 view;
uniform mat4 proj;

in vec3 in_position;
in vec3 in_normal;
in float in_coat;    // thickness (m) inside the assessed region, -1 - thickness outside

out vec4 v_normal_coat;

void main() {
    v_normal_coat = vec4(in_normal, in_coat);
    gl_Position = proj * (view * vec4(in_position, 1.0));
}
