// The bare forward pass: one headlight, Lambert, no textures, no shadows, no post-processing.
uniform vec3 light_dir;

in vec3 v_normal;
out vec4 out_colour;

void main() {
    float lambert = abs(dot(normalize(v_normal), light_dir));
    out_colour = vec4(vec3(0.1 + 0.8 * lambert), 1.0);
}
