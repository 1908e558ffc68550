inst skeleton 1 { high 1749.790039 , spine_ratio 1.000 , high_lateral_scale 0.950 ,
  low_lateral_scale 1.000 , frontal_ratio 1.000 , gender male , template "newton.tpl" , } ;
inst bone 5 { name "lhumerus" , parent joint l_shoulder_twisting , file "lhumerus.iv" ,
  group l_arm_upper l_shoulder , } ;
inst model 297 { name "right_triceps" , type muscle , group r_arm_upper r_arm_lower r_shoulder ,
  origin joint r_clav_abduct position -52.0 117.0 -34.0 keyblob 10 ,
  control joint r_scap_abduct position 0 0 10 ,
  insertion joint r_shoulder_abduct position -5.0 13.0 -13.0 keyblob 5 ,
  tendon_origin 0.0 , tendon_insertion 36.0 , mms 1 , rotation 36.0 , } ;
inst mms 1 { file "triceps_Lportion.iv" , degree_of_subdivision_on_x 10 ,
  degree_of_subdivision_on_y 5 , elasticity_horizontal 0.0 , elasticity_vertical 5.0 ,
  curvature_horizontal 0.0 , curvature_vertical 5.0 , total_mass 20.0 , damping 0.5 , } ;
