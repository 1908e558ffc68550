import bpy
s = bpy.context.active_object.musclerig_muscle

s.points = 12
s.slices = 12
s.time_step = 0.04
s.substeps = 0
s.elasticity_h = 50.0
s.elasticity_v = 200.0
s.curvature_h = 50.0
s.curvature_v = 100.0
s.total_mass = 20.0
s.damping = 2.0
s.length_stepsize = 0.005
s.integrator = 'IMPLICIT'
s.volume = 'EXACT'
s.max_contraction = 0.3
s.fiber_stiffness = 20.0
s.mode = 'DYNAMIC'
s.shape_stiffness = 200.0
s.jiggle = 0.0
