// Variance shadow map moments: normalised distance and its square (with the slope term that
// keeps steep surfaces from self-shadowing).
uniform vec3 light_pos;
uniform float light_range;

in vec3 v_world;

out vec2 out_moments;

void main() {
    float d = length(v_world - light_pos) / light_range;
    float dx = dFdx(d);
    float dy = dFdy(d);
    out_moments = vec2(d, d * d + 0.25 * (dx * dx + dy * dy));
}
