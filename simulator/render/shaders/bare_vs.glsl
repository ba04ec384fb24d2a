// The bare forward pass (benchmark peer): position and normal only.
uniform mat4 view;
uniform mat4 proj;

in vec3 in_position;
in vec3 in_normal;

out vec3 v_normal;

void main() {
    v_normal = in_normal;
    gl_Position = proj * (view * vec4(in_position, 1.0));  // as the G-buffer pass does it
}
