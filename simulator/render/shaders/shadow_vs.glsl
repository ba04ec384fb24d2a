// Shadow-map pass for the tunnel surface: distance from the spot light.
uniform mat4 light_view_proj;
uniform vec3 light_pos;

in vec3 in_position;

out vec3 v_world;

void main() {
    v_world = in_position;
    gl_Position = light_view_proj * vec4(in_position, 1.0);
}
