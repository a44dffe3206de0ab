#version 330 core
// gaitweb's soft diffuse shading, per vertex (Gouraud): llvmpipe's cost is per pixel, and pyrender's
// per-pixel PBR loop over lights made the renderer fragment-bound. Colours are sRGB, lit in linear space.
layout(location = 0) in vec3 position;
#ifdef NORMAL_LOC
layout(location = NORMAL_LOC) in vec3 normal;
#endif
#ifdef TEXCOORD_0_LOC
layout(location = TEXCOORD_0_LOC) in vec2 texcoord_0;
#endif
#ifdef COLOR_0_LOC
layout(location = COLOR_0_LOC) in vec4 color_0;
#endif
layout(location = INST_M_LOC) in mat4 inst_m;

struct DirectionalLight {
    vec3 color;
    float intensity;
    vec3 direction;
};

uniform mat4 M;
uniform mat4 V;
uniform mat4 P;
uniform vec3 ambient_light;
uniform DirectionalLight directional_lights[MAX_DIRECTIONAL_LIGHTS];
uniform int n_directional_lights;

const float WRAP = 0.35;  // wrapped diffuse: light reaches a little past the terminator (soft look)
const float PI = 3.141592653589793;

out vec3 irradiance;
#ifdef TEXCOORD_0_LOC
out vec2 uv_0;
#endif
#ifdef COLOR_0_LOC
out vec4 color_multiplier;
#endif

void main()
{
    mat4 model = M * inst_m;
    gl_Position = P * V * model * vec4(position, 1.0);
    irradiance = ambient_light;
#ifdef NORMAL_LOC
    vec3 n = normalize(mat3(transpose(inverse(model))) * normal);
    for (int i = 0; i < n_directional_lights; i++) {
        float lambert = max((dot(n, -directional_lights[i].direction) + WRAP) / (1.0 + WRAP), 0.0);
        irradiance += lambert * directional_lights[i].intensity / PI * directional_lights[i].color;
    }
#endif
#ifdef TEXCOORD_0_LOC
    uv_0 = texcoord_0;
#endif
#ifdef COLOR_0_LOC
    color_multiplier = color_0;
#endif
}
