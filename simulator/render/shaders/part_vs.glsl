// Instanced solid parts (robot links, light housings): a unit mesh per instance transformed
// by its model matrix, with a per-instance colour.
uniform mat4 view;
uniform mat4 proj;

in vec3 in_position;
in vec3 in_normal;
in vec4 in_model0;
in vec4 in_model1;
in vec4 in_model2;
in vec4 in_model3;
in vec4 in_colour;   // rgb albedo (linear), a = specular

out vec3 v_normal;
out vec4 v_colour;

void main() {
    mat4 model = mat4(in_model0, in_model1, in_model2, in_model3);
    vec4 view_pos = view * model * vec4(in_position, 1.0);
    v_normal = normalize(mat3(model) * in_normal);  // parts are scaled; close enough for shading
    v_colour = in_colour;
    gl_Position = proj * view_pos;
}
