// The jet's shell (a truncated cone around its axis), world positions through.
uniform mat4 view;
uniform mat4 proj;

in vec3 in_position;
out vec3 v_world;
out float v_depth;

void main() {
    vec4 view_pos = view * vec4(in_position, 1.0);
    v_world = in_position;
    v_depth = -view_pos.z;
    gl_Position = proj * view_pos;
}
