// Instanced solid parts (robot links, light housings): a unit mesh per instance transformed
// by its model matrix, with a per-instance paint (its index in the frame's palette).
uniform mat4 view;
uniform mat4 proj;

in vec3 in_position;
in vec3 in_normal;
in vec4 in_model0;
in vec4 in_model1;
in vec4 in_model2;
in vec4 in_model3;
in float in_paint;   // index of the paint in the frame's palette

out vec3 v_normal;
flat out float v_paint;

void main() {
    mat4 model = mat4(in_model0, in_model1, in_model2, in_model3);
    vec4 view_pos = view * model * vec4(in_position, 1.0);
    // the normal matrix: the cofactor matrix of the model's 3x3 (its inverse transpose times
    // its determinant, which is positive), exact for any scale of a part
    mat3 m = mat3(model);
    mat3 normal_matrix = mat3(cross(m[1], m[2]), cross(m[2], m[0]), cross(m[0], m[1]));
    v_normal = normalize(normal_matrix * in_normal);
    v_paint = in_paint;
    gl_Position = proj * view_pos;
}
