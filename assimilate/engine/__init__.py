"""The bpy-free engine: body model, states, inverse dynamics, costs and the stages."""
