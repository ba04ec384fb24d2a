// Particles (jet, rebound, dust, mist) as round point sprites sized in metres.
uniform mat4 view;
uniform mat4 proj;
uniform float pixels_per_unit;   // viewport height / (2 tan(fov / 2))

in vec3 in_position;
in float in_size;                // diameter, metres
in vec4 in_colour;               // linear rgb (HDR), alpha

out vec4 v_colour;
out float v_depth;

void main() {
    vec4 view_pos = view * vec4(in_position, 1.0);
    v_colour = in_colour;
    v_depth = -view_pos.z;
    gl_Position = proj * view_pos;
    gl_PointSize = clamp(in_size * pixels_per_unit / max(v_depth, 0.05), 1.0, 96.0);
}
