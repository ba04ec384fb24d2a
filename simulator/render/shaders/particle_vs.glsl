// Particles (jet, rebound, dust, mist) as round point sprites sized in metres.
uniform mat4 view;
uniform mat4 proj;
uniform float pixels_per_unit;   // viewport height / (2 tan(fov / 2))

in vec3 in_position;
in float in_size;                // diameter, metres
in vec4 in_colour;               // linear rgb (HDR), alpha
in float in_solid;               // 1: a lump of concrete, 0: a puff of haze

out vec4 v_colour;
out float v_depth;
out float v_solid;

void main() {
    vec4 view_pos = view * vec4(in_position, 1.0);
    v_colour = in_colour;
    v_solid = in_solid;
    v_depth = -view_pos.z;
    gl_Position = proj * view_pos;
    float pixels = in_size * pixels_per_unit / max(v_depth, 0.05);
    // a lump smaller than two pixels is drawn at two, its alpha thinned to keep its coverage
    v_colour.a *= min(1.0, pixels * pixels / 4.0);
    gl_PointSize = clamp(pixels, 2.0, 128.0);
}
