inst skeleton 1 { high 1749.79 , template "newton.tpl" , } ;
inst skin 2 { rays 16 , sections 6 , threshold 0.6 , } ;
inst model 3 { name “typographic” , type muscle , group r_arm_upper r_shoulder , origin joint r_clav_abduct position -52.0 117.0 -34.0 keyblob 10 , } ;
