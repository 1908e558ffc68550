BODY{
  DEFAULT version 2{
    newton /* BODY name */
    0 /* orientation_mode */
    0 /* handling_mode */
    1749.790039, /* total_height */
    newton.jts /* jointfile */
  }
  TEMPLATE{
    SKELETON{
      DEFAULT version 2{
        991.672302, /* virtual_floor to average_position */
        [2.418400, 2.418400, 2.418400], /* spine orientation at SKELETON_t root */
        [-101.871582, 73.919609, -4.117652], /* spine_origin to right thigh origin */
        [-101.871704, -73.919426, -4.117520], /* spine_origin to left thigh origin */
        [-0.010300, -0.011734, -1.693214], /* right thigh orientation */
        [0.010300, 0.011731, -1.693214], /* left thigh orientation */
        [0.000000, 0.000000, 411.953033], /* right thigh to knee origin */
        [0.000000, 0.000008, 411.953064], /* left thigh to knee origin */
        [-1.212595, -1.176865, -1.189832], /* right knee orientation */
        [-1.229885, -1.197653, -1.174996], /* left knee orientation */
        [0.000046, 0.000008, 401.475861], /* right knee to ankle origin */
        [0.000061, -0.000023, 401.475830], /* left knee to ankle origin */
        [-1.502421, -0.540924, -0.547279], /* right ankle orientation */
        [-1.503301, -0.541231, -0.547102], /* left ankle orientation */
        [21.616852, -43.874802, 4.394569], /* right ankle to subtalar origin */
        [21.616806, -43.874752, -4.394562], /* left ankle to subtalar origin */
        [2.418400, 2.418400, 2.418400], /* right subtalar orientation */
        [2.418400, 2.418400, 2.418400], /* left subtalar orientation */
        [-2.738144, 68.604851, 76.277702], /* right subtalar to mid_foot origin */
        [2.738144, 68.604843, 76.277702], /* left subtalar to mid_foot origin */
        [-0.613944, -0.613944, -1.482191], /* right mid_foot orientation */
        [-0.613944, -0.613944, -1.482191], /* left mid_foot orientation */
        [-19.281097, -11.464905, 76.574196], /* right mid_foot to toe origin */
        [-19.281090, 11.464890, 76.574219], /* left mid_foot to toe origin */
        [-1.472331, -1.396776, -1.006739], /* right toe orientation */
        [1.892547, 0.000000, 0.000000], /* left toe orientation */
        [-4.744949, 2.643600, -40.459183], /* right subtalar to heel_extr origin */
        [4.745026, 2.643600, -40.459175], /* left subtalar to heel_extr origin */
        [-8.021149, -21.235008, -4.490200], /* right toe to toe_base origin */
        [-21.627743, -6.892395, -4.490200], /* left toe to toe_base origin */
        [66.296280, -18.495390, 17.362267], /* right toe to toe_extr origin */
        [-14.980485, 67.177818, 17.362259], /* left toe to toe_extr origin */
        [0.455816, 100.406921, 0.000000], /* spine_origin to vertebra 2 */
        [-23.889797, 63.973267, 0.000000], /* vertebra 2 to vertebra 3 */
        [-30.142960, 92.790527, 0.000000], /* vertebra 3 to vertebra 4 */
        [-6.816246, 98.814453, 0.000000], /* vertebra 4 to vertebra 5 */
        [0.000000, 31.044636, 113.963257], /* vertebra 5 to vertebra 6 */
        [11.624201, 59.974854, 0.000000], /* vertebra 6 to vertebra 7 */
        [4.741905, 43.754150, 0.000000], /* vertebra 7 to vertebra 8 */
        [0.000000, 25.239624, -0.916649], /* vertebra 8 to head_origin */
        [126.061958, 87.529907, 2.161572], /* vertebra 8 to vision_origin */
        [0.000000, -1.570796, 0.000000], /* vision orientation */
        [18.479637, 184.440308, 0.000000], /* virtual floor to head_top */
        [19.424742, 83.896637, 77.841187], /* vertebra 5 to right clav origin */
        [-19.425478, 83.896667, 77.841187], /* vertebra 5 to left clav origin */
        [-1.285471, -1.145968, -1.483492], /* right clav orientation */
        [0.118648, -2.025823, -2.071134], /* left clav orientation */
        [136.570251, -0.000023, -0.000122], /* right clav to scap origin */
        [0.000038, 136.570282, -0.000122], /* left clav origin to scap origin */
        [-1.456047, -0.189408, 0.167290], /* right scapular orientation */
        [0.190635, 1.435479, -0.164896], /* left scapular orientation */
        [50.670410, 0.000000, 0.000000], /* right scap to shoulder origin */
        [0.000015, 50.670532, -0.000031], /* left scap to shoulder origin */
        [-0.011693, -0.136994, -0.111902], /* right shoulder orientation */
        [-2.020111, -2.260689, -0.131137], /* left shoulder orientation */
        [0.000004, 0.000061, 281.141296], /* right shoulder to elbow origin */
        [0.000031, -0.000122, 281.141113], /* left shoulder to elbow origin */
        [-0.038254, 2.006382, 2.330884], /* right elbow orientation */
        [-0.038175, 2.324522, 2.004682], /* left elbow orientation */
        [0.000092, -0.000687, 242.189331], /* right elbow to wrist origin */
        [0.000031, -0.000261, 242.189270], /* left elbow to wrist origin */
        [-1.057000, -1.300000, -1.057000], /* right wrist orientation */
        [1.057000, -1.300000, 1.057000], /* left wrist orientation */
        [12.312910, 70.473083, 0.171967], /* right wrist to hand center */
        [-12.367798, 70.458801, 0.836884], /* left wrist to hand center */
        [0.000000, 0.000000, 0.000000], /* right hand center orientation */
        [0.000000, 0.000000, 0.000000], /* left hand center orientation */
      }
      RIGHT_HAND{
        [15.217391, 0.000000, 1.086957], /* wrist to pinky metac. origin */
        [1.210000, 1.106000, 0.904000], /* metac_pinky_fl orientation */
        [86.413040, -0.434783, -5.880435], /* metac_pinky_fl to pinky_fl1 origin */
        [-0.156000, -0.410000, 0.030000], /* pinky_fl1 orientation */
        32.608696, /* pinky_fl1 to pinky_fl2 origin */
        19.565216, /* pinky_fl2 to pinky_fl3 origin */
        19.565216, /* pinky_fl3 to extrema origin */
        [1.194000, 1.143000, 0.972000], /* metac_ring_fl orientation */
        [95.543480, -2.173913, -5.326087], /* metac_ring_fl to ring_fl1 origin */
        [-0.208000, -0.160000, 0.149000], /* ring_fl1 orientation */
        40.217392, /* ring_fl1 to ring_fl2 origin */
        27.173912, /* ring_fl2 to ring_fl3 origin */
        26.086956, /* ring_fl3 to extrema origin */
        [97.173912, -18.369564, -6.413043], /* middle to middle_fl1 origin */
        [-0.201000, -0.056000, -0.142000], /* middle_fl1 orientation */
        48.913044, /* middle_fl1 to middle_fl2 origin */
        29.347826, /* rightmiddle_fl2 to middle_fl3 origin */
        22.826086, /* middle_fl3 to extrema origin */
        [-5.434783, 0.000000, 0.000000], /* wrist to index metac. origin */
        [95.326080, -26.413042, -22.608694], /* metac_index_fl to index_fl1 origin */
        [-0.195000, 0.206000, -0.177000], /* index_fl1 orientation */
        43.478260, /* index_fl1 to index_fl2 origin */
        23.913044, /* index_fl2 to index_fl3 origin */
        21.739130, /* index_ext to extrema origin */
        [-25.760870, 25.108696, -28.369566], /* wrist to thumb origin */
        [-1.004000, -1.499000, -0.944000], /* thumb_piv orientation */
        [0.490000, -0.207000, 0.581000], /* thumb_fl1 orientation */
        43.478260, /* thumb_fl1 to thumb_fl2 origin */
        35.869564, /* thumb_fl2 to thumb_fl3 origin */
        30.434782, /* thumb_fl3 to extrema origin */
      }
      LEFT_HAND{
        [-15.217391, 0.000000, 1.086957], /* wrist to pinky metac. origin */
        [0.950000, 1.450000, 1.273000], /* metac_pinky_fl orientation */
        [86.413040, -0.434783, 5.880435], /* metac_pinky_fl to pinky_fl1 origin */
        [0.156000, 0.410000, 0.030000], /* pinky_fl1 orientation */
        32.608696, /* pinky_fl1 to pinky_fl2 origin */
        19.565216, /* pinky_fl2 to pinky_fl3 origin */
        19.565216, /* pinky_fl3 to extrema origin */
        [1.008360, 1.397000, 1.239000], /* metac_ring_fl orientation */
        [95.543480, -2.173913, 5.326087], /* metac_ring_fl to ring_fl1 origin */
        [0.208000, 0.160000, 0.149000], /* ring_fl1 orientation */
        40.217392, /* ring_fl1 to ring_fl2 origin */
        27.173912, /* ring_fl2 to ring_fl3 origin */
        26.086956, /* ring_fl3 to extrema origin */
        [97.173912, -18.369564, 6.413043], /* mmiddle to middle_fl1 origin */
        [0.201000, 0.056000, -0.142000], /* middle_fl1 orientation */
        48.913044, /* middle_fl1 to middle_fl2 origin */
        29.347826, /* rightmiddle_fl2 to middle_fl3 origin */
        22.826086, /* middle_fl3 to extrema origin */
        [5.434783, 0.000000, 0.000000], /* wrist to index metac. origin */
        [95.326080, -26.413042, 22.608694], /* metac_index_fl to index_fl1 origin */
        [0.195000, -0.206000, -0.177000], /* index_fl1 orientation */
        43.478260, /* index_fl1 to index_fl2 origin */
        23.913044, /* index_fl2 to index_fl3 origin */
        21.739130, /* index_ext to extrema origin */
        [25.760870, 25.108696, -28.369566], /* wrist to thumb origin */
        [-1.589000, -1.064000, -1.333000], /* thumb_piv orientation */
        [-0.490000, -0.207000, -0.581000], /* thumb_fl1 orientation */
        43.478260, /* thumb_fl1 to thumb_fl2 origin */
        35.869564, /* thumb_fl2 to thumb_fl3 origin */
        30.434782, /* thumb_fl3 to extrema origin */
      }
      RIGHT_FOOT{
        [14.000000, 0.000000, 1.000000], /* wrist to pinky metac. origin */
        [1.210000, 1.106000, 0.904000], /* metac_pinky_fl orientation */
        [79.500000, -0.400000, -5.410000], /* metac_pinky_fl to pinky_fl1 origin */
        [-0.156000, -0.410000, 0.030000], /* pinky_fl1 orientation */
        30.000000, /* pinky_fl1 to pinky_fl2 origin */
        18.000000, /* pinky_fl2 to pinky_fl3 origin */
        18.000000, /* pinky_fl3 to extrema origin */
        [1.194000, 1.143000, 0.972000], /* metac_ring_fl orientation */
        [87.900002, -2.000000, -4.900000], /* metac_ring_fl to ring_fl1 origin */
        [-0.208000, -0.160000, 0.149000], /* ring_fl1 orientation */
        37.000000, /* ring_fl1 to ring_fl2 origin */
        25.000000, /* ring_fl2 to ring_fl3 origin */
        24.000000, /* ring_fl3 to extrema origin */
        [89.400002, -16.900000, -5.900000], /* mmiddle to middle_fl1 origin */
        [-0.201000, -0.056000, -0.142000], /* middle_fl1 orientation */
        45.000000, /* middle_fl1 to middle_fl2 origin */
        27.000000, /* rightmiddle_fl2 to middle_fl3 origin */
        21.000000, /* middle_fl3 to extrema origin */
        [-5.000000, 0.000000, 0.000000], /* wrist to index metac. origin */
        [87.699997, -24.299999, -20.799999], /* metac_index_fl to index_fl1 origin */
        [-0.195000, 0.206000, -0.177000], /* index_fl1 orientation */
        40.000000, /* index_fl1 to index_fl2 origin */
        22.000000, /* index_fl2 to index_fl3 origin */
        20.000000, /* index_ext to extrema origin */
        [-23.700001, 23.100000, -26.100000], /* wrist to thumb origin */
        [-1.004000, -1.499000, -0.944000], /* thumb_piv orientation */
        [0.490000, -0.207000, 0.581000], /* thumb_fl1 orientation */
        40.000000, /* thumb_fl1 to thumb_fl2 origin */
        33.000000, /* thumb_fl2 to thumb_fl3 origin */
        28.000000, /* thumb_fl3 to extrema origin */
      }
      LEFT_FOOT{
        [-14.000000, 0.000000, 1.000000], /* wrist to pinky metac. origin */
        [0.950000, 1.450000, 1.273000], /* metac_pinky_fl orientation */
        [79.500000, -0.400000, 5.410000], /* metac_pinky_fl to pinky_fl1 origin */
        [0.156000, 0.410000, 0.030000], /* pinky_fl1 orientation */
        30.000000, /* pinky_fl1 to pinky_fl2 origin */
        18.000000, /* pinky_fl2 to pinky_fl3 origin */
        18.000000, /* pinky_fl3 to extrema origin */
        [1.008360, 1.397000, 1.239000], /* metac_ring_fl orientation */
        [87.900002, -2.000000, 4.900000], /* metac_ring_fl to ring_fl1 origin */
        [0.208000, 0.160000, 0.149000], /* ring_fl1 orientation */
        37.000000, /* ring_fl1 to ring_fl2 origin */
        25.000000, /* ring_fl2 to ring_fl3 origin */
        24.000000, /* ring_fl3 to extrema origin */
        [89.400002, -16.900000, 5.900000], /* mmiddle to middle_fl1 origin */
        [0.201000, 0.056000, -0.142000], /* middle_fl1 orientation */
        45.000000, /* middle_fl1 to middle_fl2 origin */
        27.000000, /* rightmiddle_fl2 to middle_fl3 origin */
        21.000000, /* middle_fl3 to extrema origin */
        [5.000000, 0.000000, 0.000000], /* wrist to index metac. origin */
        [87.699997, -24.299999, 20.799999], /* metac_index_fl to index_fl1 origin */
        [0.195000, -0.206000, -0.177000], /* index_fl1 orientation */
        40.000000, /* index_fl1 to index_fl2 origin */
        22.000000, /* index_fl2 to index_fl3 origin */
        20.000000, /* index_ext to extrema origin */
        [23.700001, 23.100000, -26.100000], /* wrist to thumb origin */
        [-1.589000, -1.064000, -1.333000], /* thumb_piv orientation */
        [-0.490000, -0.207000, -0.581000], /* thumb_fl1 orientation */
        40.000000, /* thumb_fl1 to thumb_fl2 origin */
        33.000000, /* thumb_fl2 to thumb_fl3 origin */
        28.000000, /* thumb_fl3 to extrema origin */
      }
    }
  }
}
