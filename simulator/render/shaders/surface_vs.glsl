// Tunnel surface into the G-buffer: current normal and concrete thickness. The world position
// is not passed on: the fragment shader rebuilds it from the depth, which keeps the per-triangle
// interpolation set-up small (it dominates on a software rasteriser with millions of triangles).
uniform mat4 view;
uniform mat4 proj;

in vec3 in_position;
in vec3 in_normal;
in float in_thickness;
in float in_assessed;

out vec3 v_normal;
out float v_coat;   // thickness (m) inside the assessed region, -1 - thickness outside

void main() {
    vec4 view_pos = view * vec4(in_position, 1.0);
    v_normal = in_normal;
    v_coat = in_assessed > 0.5 ? in_thickness : -1.0 - in_thickness;
    gl_Position = proj * view_pos;
}
