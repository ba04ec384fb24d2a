// Marks the pixels near geometric edges in the output's depth buffer for the anti-aliasing
// pass (its early depth test then skips the rest): one point per texel of the quarter-size
// edge target (the occlusion pass's second), drawn at depth 0 where the texel is an edge and
// moved outside the clip volume where it is not. The point size (set by the renderer) covers the texels a
// bilinear tap of the marks would reach.
uniform sampler2D edges_tex;

void main() {
    ivec2 grid = textureSize(edges_tex, 0);
    ivec2 texel = ivec2(gl_VertexID % grid.x, gl_VertexID / grid.x);
    vec2 uv = (vec2(texel) + 0.5) / vec2(grid);
    bool edge = texelFetch(edges_tex, texel, 0).r > 0.0;
    gl_Position = edge ? vec4(uv * 2.0 - 1.0, -1.0, 1.0) : vec4(0.0, 0.0, 2.0, 1.0);
}
