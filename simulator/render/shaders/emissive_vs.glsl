// Forward-drawn emissive geometry (the nozzle-path thread, drill targets, the aim marker):
// world positions with a per-vertex HDR colour.
uniform mat4 view;
uniform mat4 proj;

in vec3 in_position;
in vec4 in_colour;

out vec4 v_colour;

void main() {
    v_colour = in_colour;
    gl_Position = proj * view * vec4(in_position, 1.0);
}
