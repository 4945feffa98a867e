# A quintic polynomial per axis and for yaw (the paper's eq. 1): p(t) = sum a_i t^i, t in [0, duration_s].
float64 duration_s
float64[6] x
float64[6] y
float64[6] z
float64[6] yaw
