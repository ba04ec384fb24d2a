// Shadow-map pass for instanced parts.
uniform mat4 light_view_proj;
uniform vec3 light_pos;

in vec3 in_position;
in vec4 in_model0;
in vec4 in_model1;
in vec4 in_model2;
in vec4 in_model3;

out vec3 v_world;

void main() {
    mat4 model = mat4(in_model0, in_model1, in_model2, in_model3);
    vec4 world = model * vec4(in_position, 1.0);
    v_world = world.xyz;
    gl_Position = light_view_proj * world;
}
