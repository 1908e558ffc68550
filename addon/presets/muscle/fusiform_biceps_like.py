import bpy
s = bpy.context.active_object.musclerig_muscle

s.points = 12
s.slices = 12
s.time_step = 0.01
s.substeps = 0
s.elasticity_h = 2.0
s.elasticity_v = 5.0
s.curvature_h = 2.0
s.curvature_v = 5.0
s.total_mass = 20.0
s.damping = 3.0
s.length_stepsize = 0.005
s.integrator = 'RK4'
s.volume = 'EXACT'
s.max_contraction = 0.3
s.fiber_stiffness = 2.0
s.mode = 'QUASI_STATIC'
s.shape_stiffness = 50.0
s.jiggle = 0.0
