import bpy
s = bpy.context.active_object.musclerig_muscle

s.points = 8
s.slices = 7
s.time_step = 0.4
s.substeps = 0
s.elasticity_h = 0.0
s.elasticity_v = 5.0
s.curvature_h = 0.0
s.curvature_v = 5.0
s.total_mass = 16.0
s.damping = 0.5
s.length_stepsize = 0.0005
s.integrator = 'RK4'
s.volume = 'APPROX'
s.max_contraction = 0.3
s.fiber_stiffness = 0.0
s.mode = 'DYNAMIC'
s.shape_stiffness = 0.0
s.jiggle = 0.0
